"""HTML for notebooks (`_repr_html_`): a result's table, notes and warnings, escaped."""

from html import escape


def number(x, fmt="{:.5g}"):
    """x as text for a table cell: "-" for None or NaN."""
    return "-" if x is None or x != x else fmt.format(x)


def block(title, header, rows, *, notes=(), warnings=(), text=None):
    """An HTML block: a bold title, a table of `rows` (lists of cells as text) under
    `header`, lines of `notes`, the `warnings` as a list, and (if given) the plain
    `text` report folded under a "full report" summary."""
    cells = "".join(f"<th style='text-align:left'>{escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td style='text-align:{'left' if j == 0 else 'right'}'>{escape(c)}</td>"
                                    for j, c in enumerate(row)) + "</tr>" for row in rows)
    out = [f"<div><b>{escape(title)}</b>", f"<table><thead><tr>{cells}</tr></thead><tbody>{body}</tbody></table>"]
    out += [f"<div>{escape(n)}</div>" for n in notes]
    if warnings:
        out.append("<div><b>Warnings</b><ul>" + "".join(f"<li>{escape(w)}</li>" for w in warnings) + "</ul></div>")
    if text is not None:
        out.append(f"<details><summary>full report</summary><pre>{escape(text)}</pre></details>")
    return "\n".join(out) + "</div>"
