# sltwin study motion with the reconstruction's group normalisation (`sltwin reconstruct
# --normalize group`: each commanded fringe frequency's frames centred and scaled on their own).
# Every other key keeps motion.yaml's default; scripts/fidelity runs both and the report shows both.
normalize: group
