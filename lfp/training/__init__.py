"""Training the six predictors: which episodes feed which network, the training of one predictor, the training of a models folder."""
