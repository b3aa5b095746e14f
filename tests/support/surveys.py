"""Edits of a survey's files, for the tests of bad input."""

import pandas as pd


def edit_poses(survey, **cells):
    """Set poses.csv cells: ``column=(row, value)``, written back as text."""
    poses = pd.read_csv(survey / "poses.csv", dtype=str)
    for column, (row, value) in cells.items():
        poses.loc[row, column] = value
    poses.to_csv(survey / "poses.csv", index=False)
    return poses
