"""Measurements of the miner against recorded ground truth."""
