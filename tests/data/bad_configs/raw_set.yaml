camera: !!set {a, b}
