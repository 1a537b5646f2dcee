"""Ask/tell campaigns: :class:`~icee_bo.core.campaign.Campaign` and the names it has been
imported by (the code lives in :mod:`icee_bo.core`)."""

from icee_bo.core.campaign import Asked, Best, Campaign
from icee_bo.core.campaign_file import CAMPAIGN_SCHEMA
from icee_bo.core.encoding import CandidateEncoder, encode_candidates

__all__ = ["Campaign", "Asked", "Best", "encode_candidates", "CandidateEncoder", "CAMPAIGN_SCHEMA"]
