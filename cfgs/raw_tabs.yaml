camera:
	type: sim
