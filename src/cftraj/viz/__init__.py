"""Terminal tables, progress bars and figures."""
