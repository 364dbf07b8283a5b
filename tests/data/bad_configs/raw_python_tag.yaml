camera: !!python/object:os.system {}
