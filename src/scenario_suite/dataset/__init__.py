"""Making the language-driving dataset with the simulator: drives, labels, checks, pictures."""
