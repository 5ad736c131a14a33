"""Helpers of the graph tests (imported as ``helpers``; standin_driver.py runs as a script)."""
