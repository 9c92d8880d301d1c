"""Reading the run store: statistics across seeds, figures, the claim-by-claim report."""
