"""File formats both the build side and the tools read: annotations (docs/formats/)."""
