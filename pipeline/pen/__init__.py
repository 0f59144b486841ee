"""HelpingHand's build side (§2): pen recordings simulated or imported, and the strokes of
pen libraries."""
