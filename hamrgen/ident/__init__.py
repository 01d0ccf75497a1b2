"""System identification: N4SID and the identification experiments."""
