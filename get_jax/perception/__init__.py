"""Perception: equirectangular panorama geometry, segments, point labelling, rendering."""
