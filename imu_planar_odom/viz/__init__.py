"""The paper's figures 4-9 for our tracks (:mod:`.plots`) and the demo's accuracy table."""
