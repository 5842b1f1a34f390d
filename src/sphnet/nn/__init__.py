"""sphnet.nn"""
