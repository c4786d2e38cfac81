"""Drake LeafSystems: thin adapters with named ports around the pure code of the package.

Rule: every LeafSystem lives here, one file per system, and calls numerics from the other
subpackages (which never import Drake).
"""
