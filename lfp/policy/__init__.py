"""Algorithm 1: the action whose predicted image is closest to the predicted human next image; the policy loaded from a models folder; what to do when the puck is seen again where it was."""
