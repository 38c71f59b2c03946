"""falsify"""
