"""Control and observation spillover: truth models, truncation designs, the paper's realisations."""
