"""Design pipeline: vehicle file -> H-infinity controller -> proven fixed-point C tables."""
