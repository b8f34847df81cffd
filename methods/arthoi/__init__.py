"""The ArtHOI method (paper §3; DESIGN.md §5): flow-based part segmentation and reconstruction."""
