"""Leaf utilities, the bottom layer: they import nothing else of the package.

* :mod:`.yaml_io`: the one YAML reader (size, duplicate-key and alias-expansion checks);
* :mod:`.files`: output files and folders (writability checks, the one atomic write);
* :mod:`.progress`: the progress line of a long loop;
* :mod:`.threads`: the BLAS thread policy applied on import.
"""
