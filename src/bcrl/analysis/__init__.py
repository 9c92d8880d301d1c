"""Reading the run store: statistics (rliable), figures, the claim-by-claim report."""
