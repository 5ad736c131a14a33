"""Analysis of recordings, plots and offscreen rendering."""
