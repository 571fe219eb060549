"""exotrial.session"""
