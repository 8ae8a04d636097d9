"""Machine definitions shipped with sculptcam (configs/machines/*.yaml)."""
