"""leafcube: flatten Source-engine BSP trees and leaf ambient cubes into web-ready sidecars."""

__version__ = "0.2.0"
