"""sphnet.training"""
