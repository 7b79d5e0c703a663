"""The package version, in a module of its own: modules inside the package read it from here
rather than from the package face, which imports the environments."""

__version__ = "0.1.0"
