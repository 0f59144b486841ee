"""The painting studio: artists paint in the browser with released libraries (docs/studio.md)."""
