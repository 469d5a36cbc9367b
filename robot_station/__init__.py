"""Robot station: simulated iCub, whole-body controller, predictor, blending, cameras."""
