"""`python -m jaxpen`: the `jaxpen` command, for an environment without its script."""

if __name__ == "__main__":
    from ._cli.main import run

    run()
