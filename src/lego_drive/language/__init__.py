"""Language understanding of the learned agent: free text -> atomic steps, or a refusal."""
from lego_drive.language.understand import CommandUnderstanding, Understanding, UnderstandingError

__all__ = ["CommandUnderstanding", "Understanding", "UnderstandingError"]
