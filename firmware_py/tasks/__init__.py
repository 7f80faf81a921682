"""One module per firmware task."""
