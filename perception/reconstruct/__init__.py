"""Static scene reconstruction: an intensity image from the noise events of a static view."""
