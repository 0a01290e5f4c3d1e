"""The offline margin study of the case study: the capacity boundary, the slip / twist model, the analysis of a sweep."""
