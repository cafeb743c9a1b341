"""Fork-aware curation of LeRobot datasets: mine the pairs of a dataset, apply a rule, and write the truncation
table, a curated LeRobotDataset and a report (`curate`), or filter a dataset without copying (`filter`)."""
