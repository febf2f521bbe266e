"""Qt widgets only: main window, tabs, views and thin workers. The only Qt-importing package."""
