"""Episode videos and plots."""
