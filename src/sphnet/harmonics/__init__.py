"""sphnet.harmonics"""
