"""Owns the Qt widgets: main window, tabs, views and thin workers; the only Qt package.
May import services and everything below it, never app (docs/architecture.md, Package map).
"""
