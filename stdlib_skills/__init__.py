"""The standard skill library: `.sk` declarations (loaded by `use stdlib.NAME`) and the Python
implementations of its skills, registered under the `skilang.skills` entry-point group."""
