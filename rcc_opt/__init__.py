"""rcc_opt: robust design of Remote Center Compliance supports (Whitney 1982)."""

__version__ = "0.1.0"
