"""``torchvision.transforms`` stand-in: ``ToTensor`` serves image (PNG) features, which the export has none of."""


class ToTensor:
    def __init__(self) -> None:
        raise RuntimeError("torchvision stand-in: image features need the real torchvision")
