"""The package version, kept apart so that every layer can record it without importing the
package's public face."""

__version__ = "0.1.0"
