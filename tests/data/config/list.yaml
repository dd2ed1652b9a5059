# A case file whose top level is a list, not a mapping.
- case: b737-400
- method: paper
