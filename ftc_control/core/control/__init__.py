"""Controllers: (17)+(21), OFTC (22)/(42), FIDC (50), the bound of Remark 4, references."""
