"""sphnet.data"""
