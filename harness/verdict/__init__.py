"""The verdict on a run: what the truth says about each requirement.

truth (UAV and obstacle positions, true LOS of the destination) + trace
    -> margins.py       signed robustness margins, >= 0 exactly where a requirement holds
    -> requirements.py  requirement names, labels, the margins' scales, `overall`
    -> summary.py       RunSummary, the typed summary.json (written and read there only)
    -> explain.py       a failed run's explanation in a flight-test engineer's words
"""
