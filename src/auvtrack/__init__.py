"""auvtrack."""
