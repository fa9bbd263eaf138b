"""The process runtime: blocks and padding, threads and devices, the kernel cache, XLA
options."""
