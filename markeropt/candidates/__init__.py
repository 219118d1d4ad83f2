"""Candidate marker positions for the formulations: slots, exact cells, typed slots."""
from markeropt.candidates.candidates import Candidates, slot_candidates
from markeropt.candidates.exact import exact_candidates
from markeropt.candidates.typed import TypedCandidates, typed_candidates

__all__ = ["Candidates", "slot_candidates", "exact_candidates", "TypedCandidates", "typed_candidates"]
