"""The language-driving dataset: its format, command grammar and torch loader (no libsumo)."""
