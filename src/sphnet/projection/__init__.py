"""sphnet.projection"""
